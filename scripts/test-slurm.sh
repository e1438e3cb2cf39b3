#!/usr/bin/env bash
# make test-slurm: the committed test archive through a private single-node Slurm
# cluster, compared byte for byte with `fgmcal reprocess`, and the fault cases run
# for real (docs/cluster.md). Root, Debian 12, no systemd. Usage: test-slurm.sh BIN
set -uo pipefail

BIN=$(realpath "${1:?usage: test-slurm.sh path/to/fgmcal}")
REPO=$(cd "$(dirname "$0")/.." && pwd)
CLUSTER="$REPO/scripts/slurm-cluster.sh"
W=$(mktemp -d /tmp/fgmcal-slurm.XXXXXX)
# munged wants every directory above its socket searchable.
chmod 755 "$W"
C=$W/cluster
T0=$SECONDS
PASSED=0

log() { echo "[test-slurm $((SECONDS - T0))s] $*"; }
fail() {
  echo "[test-slurm] FAIL: $*" >&2
  for f in "$C"/log/slurmctld.log "$C"/log/slurmd.log; do
    [ -f "$f" ] && { echo "--- last lines of $f" >&2; tail -n 15 "$f" >&2; }
  done
  exit 1
}
cleanup() {
  local rc=$?
  # Daemons are always stopped, by their pid files.
  bash "$CLUSTER" stop "$C" >/dev/null 2>&1 || true
  if [ $rc = 0 ]; then rm -rf "$W"; else echo "[test-slurm] work tree kept: $W" >&2; fi
  exit $rc
}
trap cleanup EXIT
trap 'fail "interrupted"' INT TERM

bash "$CLUSTER" install || fail "cannot install Slurm"
timeout 120 bash "$CLUSTER" start "$C" 8 || fail "cannot start the private cluster"
export SLURM_CONF=$C/slurm.conf
export SOURCE_DATE_EPOCH=1700000000

cp -a "$REPO/testdata/sim1x/l1" "$W/l1"
cat > "$W/cluster.toml" <<'EOF'
[plan]
offsets_block_orbits = 2
products_block_days = 2
screen_task_files = 2
EOF
RUN_ARGS=(--l1 ../l1 --out out --config ../cluster.toml)

# The reference: one machine.
mkdir -p "$W/ref"
log "reference: fgmcal reprocess"
(cd "$W/ref" && timeout 300 "$BIN" reprocess "${RUN_ARGS[@]}" --json > report.json) \
  || fail "reprocess failed"

# Products, tables and offsets equal byte for byte; catalogues dump equal; no
# temporary file anywhere.
compare() {
  local run=$1 a b
  a=$W/ref/out; b=$W/$run/out
  local fa fb
  # The run report (report/) is reprocess's own: a cluster run writes none yet.
  fa=$(cd "$a" && find . -type f ! -path './slurm/*' ! -path './report/*' ! -name catalogue.sqlite ! -name '.lock' | sort)
  fb=$(cd "$b" && find . -type f ! -path './slurm/*' ! -path './report/*' ! -name catalogue.sqlite ! -name '.lock' | sort)
  [ -n "$fa" ] || fail "$run: the reference wrote no file"
  [ "$fa" = "$fb" ] || { diff <(echo "$fa") <(echo "$fb") >&2; fail "$run: not the same files as reprocess"; }
  local n=0
  while read -r f; do
    cmp -s "$a/$f" "$b/$f" || fail "$run: $f differs from reprocess"
    n=$((n + 1))
  done <<< "$fa"
  local tmp
  tmp=$(find "$b" -name '.*.tmp')
  [ -z "$tmp" ] || fail "$run: temporary files left: $tmp"
  "$BIN" catalogue dump --out "$a" > "$W/ref.dump" || fail "dump of the reference catalogue"
  "$BIN" catalogue dump --out "$b" > "$W/$run.dump" || fail "$run: no catalogue"
  cmp -s "$W/ref.dump" "$W/$run.dump" || { diff "$W/ref.dump" "$W/$run.dump" | head -n 20 >&2; fail "$run: catalogue dump differs"; }
  log "$run: $n files identical to reprocess, catalogue dumps equal, no temporary file"
}

# The job ids a submission printed ("<stage> job <id>: ...").
jobs_of() { awk '$2 == "job" {sub(":", "", $3); print $3}' "$1" | paste -sd' '; }

# Wait (at most $1 s) until the jobs listed in file $2 have left the queue.
wait_jobs() {
  local t=$1 ids end
  ids=$(jobs_of "$2" | tr ' ' ',')
  [ -n "$ids" ] || fail "no job ids in $2"
  end=$((SECONDS + t))
  while [ -n "$(squeue -h -r -j "$ids" -t PD,R,CG,CF,RQ,S 2>/dev/null)" ]; do
    [ $SECONDS -lt $end ] || fail "jobs $ids still queued after $t s"
    sleep 1
  done
}

# Wait (at most $1 s) until a temporary file (name pattern $3, default any)
# appears under $2: a task mid-write.
wait_tmp() {
  local end=$((SECONDS + $1)) f
  while :; do
    f=$(find "$2" -name "${3:-.*.tmp}" ! -path '*/slurm/*' 2>/dev/null | head -n 1)
    [ -n "$f" ] && { echo "$f"; return 0; }
    [ $SECONDS -lt $end ] || return 1
    sleep 0.05
  done
}

submit() { # dir, extra args...
  local d=$1; shift
  mkdir -p "$W/$d"
  (cd "$W/$d" && "$BIN" slurm submit "${RUN_ARGS[@]}" --max-parallel 8 --cpus-per-task 1 "$@")
}

finish() { # dir: submit again and wait; only what is not done runs
  submit "$1" --wait --wait-timeout 200 > "$W/$1/resubmit.txt" 2>&1 \
    || { cat "$W/$1/resubmit.txt" >&2; fail "$1: the resubmission did not finish the run"; }
}

# 1. An uninterrupted cluster run (2: submitted again).
log "clean run: fgmcal slurm submit --wait"
submit clean --wait --wait-timeout 200 > "$W/clean.txt" 2>&1 \
  || { cat "$W/clean.txt" >&2; fail "clean run failed"; }
grep -q "products written" "$W/clean.txt" || { cat "$W/clean.txt" >&2; fail "clean run: no run report"; }
compare clean
RUN=$(awk '/^plan /{print $2; exit}' "$W/clean.txt")
"$BIN" slurm status "$RUN" --out "$W/clean/out" > "$W/clean.status" \
  || { cat "$W/clean.status" >&2; fail "status of a finished run is not all done"; }
# The run report equals reprocess's, times aside.
python3 - "$W/ref/report.json" "$W/clean/out/slurm/$RUN/report.json" <<'EOF' || fail "run report differs from reprocess's"
import json, sys
def norm(p):
    r = json.load(open(p))
    for i in r["instruments"]:
        i.pop("times")
        for k in ("preliminary_tables", "final_tables"):
            i[k] = [p.split("/out/")[-1].removeprefix("out/") for p in i[k]]
    for k in ("total_s", "threads"): r.pop(k)
    return r
a, b = norm(sys.argv[1]), norm(sys.argv[2])
if a != b:
    print(json.dumps(a, indent=1)[:2000], json.dumps(b, indent=1)[:2000], sep="\n----\n", file=sys.stderr)
    sys.exit(1)
EOF
PASSED=$((PASSED + 1))
# A resubmission of a finished run does nothing but the merge.
submit clean --wait --wait-timeout 100 > "$W/clean2.txt" 2>&1 || { cat "$W/clean2.txt" >&2; fail "resubmitting a finished run failed"; }
grep -q "offsets   all .* done: not submitted" "$W/clean2.txt" || { cat "$W/clean2.txt" >&2; fail "a finished run's offsets were submitted again"; }
grep -q "nothing to do" "$W/clean2.txt" || { cat "$W/clean2.txt" >&2; fail "a finished run wrote again"; }
compare clean
PASSED=$((PASSED + 1))

# 3. Grouped array elements: every stage within --max-array-size elements, the time
# and memory limits of the cost model in every script, products byte-identical at
# every grouping. The first grouping also screens the archive as array tasks.
for G in 1 2 3; do
  log "grouping: --max-array-size $G"
  extra=()
  [ $G = 1 ] && extra=(--screen tasks)
  submit group$G --wait --wait-timeout 200 --max-array-size $G "${extra[@]}" > "$W/group$G.txt" 2>&1 \
    || { cat "$W/group$G.txt" >&2; fail "grouping $G: the run failed"; }
  if [ $G = 1 ]; then
    # 9 files, 2 a task: 5 screening tasks in the one array element; then every
    # file is screened (a plan that may screen none succeeds).
    grep -q "^screen    job .*: 5 task(s) (0)$" "$W/group$G.txt" || { cat "$W/group$G.txt" >&2; fail "grouping $G: the screening was not submitted as 5 tasks in one array element"; }
    (cd "$W/group$G" && "$BIN" plan "${RUN_ARGS[@]}" --screen tasks > plan.txt 2>&1) \
      || { cat "$W/group$G/plan.txt" >&2; fail "grouping $G: the screening tasks left files unscreened"; }
  fi
  python3 - "$G" "$W"/group$G/out/slurm/*/*.sbatch <<'PY' || fail "grouping $G: a script breaks its limits"
import re, sys
g, scripts = int(sys.argv[1]), sys.argv[2:]
names = set()
for p in scripts:
    text = open(p).read()
    arr = re.search(r"^#SBATCH --array=([0-9,-]+)", text, re.M).group(1)
    n = sum(int(b) - int(a) + 1 if "-" in r else 1 for r in arr.split(",") for a, _, b in [r.partition("-")])
    if n > g:
        sys.exit(f"{p}: {n} array elements, more than {g}")
    if not re.search(r"^#SBATCH --time=\d\d:\d\d:\d\d$", text, re.M) or not re.search(r"^#SBATCH --mem=\d+M$", text, re.M):
        sys.exit(f"{p}: no --time and --mem of the cost model")
    names.add(p.rsplit("/", 1)[1])
need = {"offsets.sbatch", "fits.sbatch", "tables.sbatch", "products.sbatch", "merge-offsets.sbatch",
        "merge-fits.sbatch", "merge-tables.sbatch", "merge-products.sbatch", "reconcile.sbatch", "fold.sbatch"}
if need - names:
    sys.exit(f"scripts missing: {sorted(need - names)}")
PY
  compare group$G
  PASSED=$((PASSED + 1))
done

# 4. scancel of the run while a task writes.
log "fault: scancel mid-write"
submit cancel > "$W/cancel.txt" 2>&1 || { cat "$W/cancel.txt" >&2; fail "submit failed"; }
f=$(wait_tmp 120 "$W/cancel/out") || fail "scancel case: no task was seen mid-write"
scancel $(jobs_of "$W/cancel.txt")
log "  cancelled while $(basename "$f") was being written"
wait_jobs 60 "$W/cancel.txt"
RUN=$(awk '/^plan /{print $2; exit}' "$W/cancel.txt")
if "$BIN" slurm status "$RUN" --out "$W/cancel/out" > "$W/cancel.status"; then
  cat "$W/cancel.status" >&2; fail "a cancelled run shows as done"
fi
finish cancel
grep -q "all .* done: not submitted\|of .* task(s)" "$W/cancel/resubmit.txt" || fail "cancel: no resubmission summary"
compare cancel
PASSED=$((PASSED + 1))

# 5. SIGKILL of a task's process mid-write (its pid is in the temporary name).
log "fault: SIGKILL of a task mid-write"
submit kill > "$W/kill.txt" 2>&1 || { cat "$W/kill.txt" >&2; fail "submit failed"; }
# A products task (the longest: it writes several files) caught mid-write; the
# temporary file still there after the kill proves the kill came before its rename.
f=$(wait_tmp 120 "$W/kill/out" '.*_l2*.tmp') || fail "SIGKILL case: no products task was seen mid-write"
pid=$(basename "$f" | sed -E 's/.*\.([0-9]+)\.tmp$/\1/')
kill -9 "$pid" || fail "cannot kill task process $pid"
sleep 0.2
# The file seen may have been renamed between the look and the kill; a temporary file
# of the same process left behind (that one, or the next it had begun) still proves
# the kill came mid-write.
left=$(find "$W/kill/out" -name "*.$pid.tmp" ! -path '*/slurm/*' 2>/dev/null | head -n 1)
[ -n "$left" ] || fail "SIGKILL case: process $pid left no temporary file ($(basename "$f") was renamed before the kill landed, and no other was begun)"
log "  killed process $pid while it wrote $(basename "$left") (left partial)"
wait_jobs 120 "$W/kill.txt"
RUN=$(awk '/^plan /{print $2; exit}' "$W/kill.txt")
"$BIN" slurm status "$RUN" --out "$W/kill/out" > "$W/kill.status"
grep -q "exit code 137" "$W/kill.status" || { cat "$W/kill.status" >&2; fail "status does not show the killed task (exit code 137)"; }
finish kill
compare kill
PASSED=$((PASSED + 1))

# 6. A task that fails on bad input: an L1 file truncated after planning; the
#    file restored; the run finished by a resubmission.
log "fault: a task fails on bad input"
victim=$(find "$W/l1" -name '*_20160704_*.nc' | head -n 1)
[ -n "$victim" ] || fail "no L1 file for 2016-07-04"
cp -p "$victim" "$W/victim.bak"
submit bad > "$W/bad.txt" 2>&1 || { cat "$W/bad.txt" >&2; fail "submit failed"; }
truncate -s 4096 "$victim"
wait_jobs 120 "$W/bad.txt"
RUN=$(awk '/^plan /{print $2; exit}' "$W/bad.txt")
"$BIN" slurm status "$RUN" --out "$W/bad/out" > "$W/bad.status"
grep -q "failed, exit code 1" "$W/bad.status" || { cat "$W/bad.status" >&2; fail "status does not show a failed task"; }
grep -q "changed since the plan\|error" "$W/bad.status" || { cat "$W/bad.status" >&2; fail "status does not say why"; }
cp -p "$W/victim.bak" "$victim"
finish bad
compare bad
PASSED=$((PASSED + 1))

# 7. A node lost mid-run: slurmd and its jobs' processes killed at once, slurmd
#    started again, the run finished by a resubmission.
log "fault: node lost mid-run (slurmd killed)"
submit node > "$W/node.txt" 2>&1 || { cat "$W/node.txt" >&2; fail "submit failed"; }
wait_tmp 120 "$W/node/out" '.*_l2*.tmp' > /dev/null || fail "node case: no task was seen mid-write"
bash "$CLUSTER" kill-node "$C" || fail "cannot kill the node"
sleep 2
bash "$CLUSTER" start-slurmd "$C" || fail "slurmd does not start again"
# The jobs the node lost are failed or requeued by slurmctld; cancel what is left
# of the submission (a requeued task could also finish it) and resubmit.
end=$((SECONDS + 90))
ids=$(jobs_of "$W/node.txt" | tr ' ' ',')
while [ -n "$(squeue -h -r -j "$ids" -t R,CG 2>/dev/null)" ] && [ $SECONDS -lt $end ]; do sleep 1; done
scancel $(jobs_of "$W/node.txt") 2>/dev/null || true
wait_jobs 60 "$W/node.txt"
finish node
compare node
PASSED=$((PASSED + 1))

# 8. A merge task killed mid-write (SIGKILL; its pid is in its shard's temporary
#    name), then resubmitted. Each merge task sleeps 0.3 s after each entry it puts
#    into its shard (FGMCAL_FAILPOINT_MERGE_PAUSE_MS, which sbatch passes on), so
#    that it is caught while it writes.
log "fault: SIGKILL of a merge task mid-write"
FGMCAL_FAILPOINT_MERGE_PAUSE_MS=300 submit mergekill > "$W/mergekill.txt" 2>&1 \
  || { cat "$W/mergekill.txt" >&2; fail "submit failed"; }
shard=""
end=$((SECONDS + 150))
while [ -z "$shard" ] && [ $SECONDS -lt $end ]; do
  shard=$(find "$W/mergekill/out/slurm" -path '*/shards/.merge-products-*.sqlite.*.tmp' 2>/dev/null | head -n 1)
  [ -n "$shard" ] || sleep 0.1
done
[ -n "$shard" ] || fail "merge kill case: no merge task of the products was seen writing its shard"
pid=$(basename "$shard" | sed -E 's/.*\.([0-9]+)\.tmp$/\1/')
kill -9 "$pid" || fail "cannot kill merge task process $pid"
sleep 0.2
[ -f "$shard" ] || fail "merge kill case: $(basename "$shard") was renamed before the kill landed"
log "  killed merge process $pid while it wrote $(basename "$shard") (left partial)"
wait_jobs 120 "$W/mergekill.txt"
RUN=$(awk '/^plan /{print $2; exit}' "$W/mergekill.txt")
"$BIN" slurm status "$RUN" --out "$W/mergekill/out" > "$W/mergekill.status"
grep -q "merge-products-.* failed, exit code 137" "$W/mergekill.status" \
  || { cat "$W/mergekill.status" >&2; fail "status does not show the killed merge task (exit code 137)"; }
[ ! -f "$W/mergekill/out/slurm/$RUN/report.json" ] || fail "merge kill case: the fold ran after a merge task was killed"
finish mergekill
compare mergekill
PASSED=$((PASSED + 1))

log "PASS: $PASSED cases (clean run, finished-run resubmission, 3 groupings, scancel, SIGKILL, bad input, node lost, merge killed) in $((SECONDS - T0)) s"
