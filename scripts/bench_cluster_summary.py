#!/usr/bin/env python3
"""make bench-cluster's numbers (scripts/bench-cluster.sh).

  bench_cluster_summary.py run DIR CPUS FORMATS FILES   one run's figures as JSON
  bench_cluster_summary.py table RESULT.json...         the tables of docs/cluster.md
  bench_cluster_summary.py project RESULT.json...       the mission's projection from them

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
        "reference": usage_file(f"{ref}/time.txt") if ref != "-" else None, "products_by_instrument": kinds,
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
        ref_s = f"{ref['wall_s']:.0f} ({ref['cpu_s']:.0f})" if ref else "–"
        print(f"| {a} | {f} | {c} | {len(rs)} | {rs[0]['vectors']} | {ntasks} | {cpu:.0f} | {cpu / rs[0]['vectors'] * 1e6:.2f} "
              f"| {ref_s} "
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




# The mission (docs/cluster.md): 8 instruments, about 4100 days, 40 G vectors, about
# 2000 orbits per instrument (2-day orbits); table blocks of 2 days; the default task
# blocks (4 orbits, 4 days, 64 files a screening task) and --max-array-size 1000.
MISSION = {"vectors": 40e9, "l1_files": 8 * 4100, "tasks": {
    "screen": -(-8 * 4100 // 64), "offsets": 16000 // 4, "fits": 8 * 4100 // 2,
    "tables": 8 * 4100 // 2, "products": 8 * 4100 // 4}}
# A fits task fits its block's orbits and 3 more on each side: 2 + 6 x 1 days of
# intervals with the simulated 1-day orbits, 2 + 6 x 2 days with the mission's 2-day ones.
FITS_SCALE = (2 + 6 * 2) / (2 + 6 * 1)
MAX_ARRAY = 1000
WORK = ["screen", "offsets", "fits", "tables", "products"]


def project(paths):
    """The mission's projection, every step printed so that it can be checked."""
    runs = [json.load(open(p)) for p in paths]
    merges = sorted((r for r in runs if r["bench"] == "merge"), key=lambda r: r["records"])
    m = merges[-1] if merges else None
    med = statistics.median
    V = MISSION["vectors"]
    out = []
    # Slot time per array element besides its tasks' CPU (Slurm's start of the
    # element, the process's start): from the runs on 1 advertised CPU, where the
    # stages' spans are the sum of their elements' times.
    one = [r for r in runs if r["bench"] == "run" and r["cpus"] == 1]
    o = med([sum(r["stages"][s]["span_s"] - r["stages"][s]["cpu_s"] for s in WORK[1:])
             / sum(r["stages"][s]["elements"] for s in WORK[1:]) for r in one]) if one else 1.0
    # The hand-over between dependent jobs: next job's first start - last end.
    def gaps(r):
        st = r["stages"]
        chain = WORK + ["merge-products", "reconcile", "fold"]
        return [max(0.0, st[b]["start_s"] - st[a]["end_s"]) for a, b in zip(chain, chain[1:])
                if "start_s" in st.get(a, {}) and "start_s" in st.get(b, {})]
    h = med([g for r in runs if r["bench"] == "run" for g in gaps(r)])
    out.append(f"slot overhead per array element o = {o:.2f} s (runs on 1 CPU: Σ(span − CPU-s) / Σ elements of the work stages); "
               f"hand-over between dependent jobs h = {h:.1f} s (median gap, all runs)")
    for fmt in sorted({r["formats"] for r in runs if r["bench"] == "run"}):
        rate = [r for r in runs if r["bench"] == "run" and r["archive"] == "rate" and r["formats"] == fmt]
        scale = [r for r in runs if r["bench"] == "run" and r["archive"] == "scale" and r["formats"] == fmt]
        if not rate or not scale:
            continue
        st = lambda rs, s, k: med([r["stages"][s][k] for r in rs])
        per_task = lambda rs, s: med([r["stages"][s]["cpu_s"] / r["stages"][s]["tasks"] for r in rs])
        per_vec = lambda rs, s: med([r["stages"][s]["cpu_s"] / r["vectors"] for r in rs])
        kind = lambda k: med([r["products_by_instrument"][k]["cpu_s"] / r["products_by_instrument"][k]["vectors"] for r in rate])
        afg, dfg = kind("afg"), kind("dfg")
        out.append(f"\n### {fmt}\n")
        out.append("| stage | unit cost (measured) | mission CPU-s | tasks N | elements E (tasks each g) | largest element L, CPU-s |")
        out.append("|---|---|---|---|---|---|")
        c, big, unit = {}, {}, {}
        c["screen"] = per_vec(rate, "screen") * V
        unit["screen"] = f"{per_vec(rate, 'screen') * 1e6:.3f} µs/vector (rate)"
        big["screen"] = st(rate, "screen", "max_cpu_s")
        c["offsets"] = per_vec(rate, "offsets") * V
        unit["offsets"] = f"{per_vec(rate, 'offsets') * 1e6:.3f} µs/vector (rate)"
        # The rate archive's offsets tasks hold 4 one-day orbits, the mission's 4 two-day ones.
        big["offsets"] = 2 * st(rate, "offsets", "max_cpu_s")
        c["products"] = (afg + dfg) / 2 * V
        unit["products"] = f"AFG {afg * 1e6:.3f}, DFG {dfg * 1e6:.3f} µs/vector (rate), half the vectors each"
        big["products"] = st(rate, "products", "max_cpu_s")
        fits = max(per_task(scale, "fits"), per_task(rate, "fits")) * FITS_SCALE
        c["fits"] = fits * MISSION["tasks"]["fits"]
        unit["fits"] = (f"max(scale {per_task(scale, 'fits'):.3f}, rate {per_task(rate, 'fits'):.3f}) CPU-s/task "
                        f"× {FITS_SCALE:.2f} (2-day orbits) = {fits:.3f}")
        big["fits"] = max(st(scale, "fits", "max_cpu_s"), st(rate, "fits", "max_cpu_s")) * FITS_SCALE
        tb = max(per_task(scale, "tables"), per_task(rate, "tables"))
        c["tables"] = tb * MISSION["tasks"]["tables"]
        unit["tables"] = f"{tb:.3f} CPU-s/task (max of scale, rate)"
        big["tables"] = max(st(scale, "tables", "max_cpu_s"), st(rate, "tables", "max_cpu_s"))
        n = MISSION["tasks"]
        E, L = {}, {}
        for s in WORK:
            g = -(-n[s] // MAX_ARRAY)
            E[s] = -(-n[s] // g)
            L[s] = max(big[s], g * c[s] / n[s])
            out.append(f"| {s} | {unit[s]} | {c[s]:.0f} | {n[s]} | {E[s]} ({g}) | max({big[s]:.2f}, {g} × {c[s] / n[s]:.2f}) = {L[s]:.1f} |")
        total = sum(c.values())
        out.append(f"\nwork: {total:.0f} CPU-s = {total / 3600:.1f} CPU-hours; with o per element: "
                   f"{total + o * sum(E.values()):.0f} CPU-s of slot time")
        # Serial: the plan on the login node (one thread, per L1 file as measured by
        # every run with its screening done, plus cutting the mission's plan), the
        # tail after the products (largest merge-products task, largest reconcile task,
        # the fold) and the hand-overs between the 8 dependent jobs of the chain.
        per_file = med([r["plan"]["cpu_s"] / r["l1_files"] for r in runs if r["bench"] == "run"])
        cut = m["plan"]["cut_s"] + m["plan"]["read_s"] if m else 0.0
        plan_s = per_file * MISSION["l1_files"] + cut
        tail = (m["merge_tasks"]["max_s"] + m["reconcile_tasks"]["max_s"] + m["fold"]["wall_s"]) if m else 0.0
        hand = 8 * h
        serial = plan_s + tail + hand
        out.append(f"serial: plan {per_file * 1e3:.2f} ms/file × {MISSION['l1_files']} + cut and read {cut:.1f} s = {plan_s:.0f} s; "
                   + (f"tail {m['merge_tasks']['max_s']:.1f} + {m['reconcile_tasks']['max_s']:.1f} + {m['fold']['wall_s']:.1f} = {tail:.1f} s "
                      f"(largest merge-products task, largest reconcile task, fold at {m['records']} records); " if m else "")
                   + f"hand-overs 8 × {h:.1f} = {hand:.0f} s; total {serial:.0f} s = {serial / 60:.1f} min\n")
        out.append("| cores P | " + " | ".join(WORK) + " | serial | total |")
        out.append("|---|" + "---|" * (len(WORK) + 2))
        for P in (16, 128, 1024):
            parts = [max((c[s] + o * E[s]) / min(P, E[s]), L[s] + o) for s in WORK]
            t = sum(parts) + serial
            out.append(f"| {P} | " + " | ".join(f"{x:.0f} s" for x in parts) + f" | {serial:.0f} s | {t:.0f} s = {t / 60:.1f} min |")
    print("\n".join(out))


if __name__ == "__main__":
    if sys.argv[1] == "run":
        print(json.dumps(run(*sys.argv[2:8])))
    elif sys.argv[1] == "project":
        project(sys.argv[2:])
    else:
        table(sys.argv[2:])
