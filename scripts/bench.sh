#!/usr/bin/env bash
# `make bench`: throughput and memory of fgmcal on simulated Phase 1X archives,
# each figure a ratio against a real alternative measured in the same run:
#   bench archive (all 8 instruments, 8 days, 8/16 S/s):
#     - the nccopy floor (every L1 file copied) and the read floor (`fgmcal validate`:
#       every L1 value decoded once, with the contract checks);
#     - `reprocess` (NetCDF products) on 1 and 2 threads;
#   week (mms3 AFG + DFG, 7 days, 8/16 S/s):
#     - the tables chain (`offsets` + `tables`) against scripts/tables_numpy.py,
#       alternated, BENCH_REPEAT times each;
#     - `reprocess` with the default formats (NetCDF-4 + CDF) against its nccopy floor;
#   memory (mms2 DFG): peak RSS of `reprocess` for 7 and for 28 days of one 28-day
#     archive at 8/16 S/s, and for a simulated year at 0.5/1 S/s (the samples a day
#     holds are 16x fewer; what the driver keeps per day and per orbit is not).
# Simulated archives are cached under BENCH_CACHE, keyed by the simulator's arguments
# and source. Outputs are deleted after each step.
# Not a test: it takes about half an hour and its numbers depend on the machine.
#
# usage: scripts/bench.sh BIN
#   env: BENCH_CACHE, BENCH_WORK, BENCH_PYTHON (NumPy venv), BENCH_REPEAT (default 3),
#        BENCH_ONLY (space-separated subset of: bench week memory year)
set -euo pipefail

BIN=$(realpath "${1:-target/release/fgmcal}")
CACHE=${BENCH_CACHE:-$HOME/.cache/fgmcal/bench}
WORK=${BENCH_WORK:-build/bench}
PY=${BENCH_PYTHON:-python3}
REPEAT=${BENCH_REPEAT:-3}
ONLY=${BENCH_ONLY:-bench week memory year}
TIME=/usr/bin/time
SCRIPTS=$(realpath "$(dirname "$0")")

mkdir -p "$CACHE" "$WORK"
WORK=$(realpath "$WORK")
rm -f "$WORK"/*.time "$WORK"/*.json "$WORK"/*.rss "$WORK"/*.loadavg "$WORK"/*.bytes

# simulate NAME ARGS...: the archive's root on stdout, simulated once and cached.
simulate() {
  local name=$1
  shift
  local key
  key=$({ echo "$*"; cat src/sim/*.rs schemas/l1.json; } | sha256sum | cut -c1-12)
  local dir=$CACHE/$name-$key
  if [ ! -d "$dir/l1" ]; then
    rm -rf "$CACHE/$name"-*
    echo "simulating $name: $* (once; cached in $dir)" >&2
    "$BIN" simulate --out "$dir.part" "$@" --json >"$CACHE/$name.summary.part"
    # The truth is not needed here and is larger than the archive.
    rm -rf "$dir.part/truth"
    mv "$CACHE/$name.summary.part" "$dir.part/summary.json"
    mv "$dir.part" "$dir"
  fi
  echo "$dir"
}

{
  echo "nproc=$(nproc)"
  echo "cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //')"
  echo "mem_kb=$(grep MemTotal /proc/meminfo | awk '{print $2}')"
  echo "load_before=$(cut -d' ' -f1-3 /proc/loadavg)"
  echo "commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
  echo "repeat=$REPEAT"
} >"$WORK/machine.txt"

# Load average every 5 s while a step runs, and every second the summed RSS (KiB)
# of this binary's processes (/usr/bin/time gives the largest single process; the
# worker processes of --jobs 2 add up).
watch_load() {
  local i=0
  while :; do
    if [ $((i % 5)) = 0 ]; then cut -d' ' -f1 /proc/loadavg >>"$1"; fi
    ps -eo rss=,args= | awk -v b="$BIN" 'index($2, b) == 1 { s += $1 } END { print s + 0 }' >>"$2"
    i=$((i + 1))
    sleep 1
  done
}

step() { # name, command...
  local name=$1
  shift
  rm -f "$WORK/$name.loadavg" "$WORK/$name.rss"
  watch_load "$WORK/$name.loadavg" "$WORK/$name.rss" &
  local w=$!
  echo "  $name" >&2
  local rc=0
  "$TIME" -v -o "$WORK/$name.time" "$@" || rc=$?
  kill "$w" 2>/dev/null || true
  wait "$w" 2>/dev/null || true
  if [ "$rc" != 0 ]; then
    echo "bench: step $name failed (exit $rc); see $WORK/$name.time and its output" >&2
    return "$rc"
  fi
}

# The nccopy floor: copy every L1 file (read, inflate, deflate, write), one at a time.
copy_all() {
  find "$1" -name '*.nc' | sort | while read -r f; do
    nccopy "$f" "$2/$(basename "$f")"
  done
}
export -f copy_all

floors() { # prefix, archive
  rm -rf "$WORK/nccopy"
  mkdir -p "$WORK/nccopy"
  step "$1_nccopy" bash -c "copy_all $2/l1 $WORK/nccopy"
  du -sb "$WORK/nccopy" | cut -f1 >"$WORK/$1_nccopy.bytes"
  rm -rf "$WORK/nccopy"
  step "$1_read" "$BIN" validate "$2/l1" --json >"$WORK/$1_read.json"
}

reprocess() { # name, archive, reprocess arguments...
  local name=$1 sim=$2
  shift 2
  rm -rf "$WORK/out"
  step "$name" "$BIN" reprocess --l1 "$sim/l1" --out "$WORK/out" --json "$@" >"$WORK/$name.json"
  du -sb "$WORK/out" | cut -f1 >"$WORK/$name.bytes"
  rm -rf "$WORK/out"
}

chain() { # out: fgmcal offsets + tables, as a user runs them
  rm -rf "$1"
  "$BIN" offsets --l1 "$WEEK/l1" --out "$1" >/dev/null
  "$BIN" tables --offsets "$1" --l1 "$WEEK/l1" --out "$1" >/dev/null
}
export -f chain
export BIN

if [[ " $ONLY " == *" bench "* ]]; then
  SIM=$(simulate bench --phase 1x --start 2016-07-01 --days 8 --spacecraft mms1,mms2,mms3,mms4 \
    --instruments afg,dfg --seed 1 --rate-slow 8 --rate-fast 16 --deflate 1)
  echo "bench archive: $SIM ($(du -sh "$SIM/l1" | cut -f1))"
  echo "bench=$SIM" >>"$WORK/machine.txt"
  floors bench "$SIM"
  reprocess bench_jobs1 "$SIM" --format nc --jobs 1
  reprocess bench_jobs2 "$SIM" --format nc --jobs 2
fi

if [[ " $ONLY " == *" week "* ]]; then
  WEEK=$(simulate week --phase 1x --start 2016-08-10 --days 7 --spacecraft mms3 \
    --instruments afg,dfg --seed 7 --rate-slow 8 --rate-fast 16 --deflate 1)
  export WEEK
  echo "week archive: $WEEK ($(du -sh "$WEEK/l1" | cut -f1))"
  echo "week=$WEEK" >>"$WORK/machine.txt"
  floors week "$WEEK"
  "$PY" -c 'import numpy, scipy, h5py' || {
    echo "BENCH_PYTHON=$PY lacks numpy/scipy/h5py (make venv)" >&2
    exit 1
  }
  for i in $(seq "$REPEAT"); do
    step "chain_fgmcal_$i" bash -c "chain $WORK/chain_fgmcal"
    rm -rf "$WORK/chain_numpy"
    step "chain_numpy_$i" "$PY" "$SCRIPTS/tables_numpy.py" "$WEEK/l1" "$WORK/chain_numpy" \
      --spacecraft mms3 --instruments afg,dfg
  done
  # The two chains' final tables side by side (agreement, not speed).
  "$PY" "$SCRIPTS/compare_tables.py" "$WORK/chain_fgmcal" "$WORK/chain_numpy" \
    --json "$WORK/chain_compare.json" >"$WORK/chain_compare.txt" || true
  rm -rf "$WORK/chain_fgmcal" "$WORK/chain_numpy"
  reprocess week_default "$WEEK" --jobs 2
fi

if [[ " $ONLY " == *" memory "* ]]; then
  MEM=$(simulate memory --phase 1x --start 2016-07-01 --days 28 --spacecraft mms2 \
    --instruments dfg --seed 3 --rate-slow 8 --rate-fast 16 --deflate 1)
  echo "memory archive: $MEM ($(du -sh "$MEM/l1" | cut -f1))"
  echo "memory=$MEM" >>"$WORK/machine.txt"
  reprocess mem_days7 "$MEM" --format nc --from 2016-07-08 --to 2016-07-14
  reprocess mem_days28 "$MEM" --format nc
fi

if [[ " $ONLY " == *" year "* ]]; then
  YEAR=$(simulate year --phase 1x --start 2016-01-01 --days 365 --spacecraft mms2 \
    --instruments dfg --seed 5 --rate-slow 0.5 --rate-fast 1 --deflate 1)
  echo "year archive: $YEAR ($(du -sh "$YEAR/l1" | cut -f1))"
  echo "year=$YEAR" >>"$WORK/machine.txt"
  reprocess year_days28 "$YEAR" --format nc --from 2016-07-01 --to 2016-07-28
  reprocess year_days365 "$YEAR" --format nc
fi

echo "load_after=$(cut -d' ' -f1-3 /proc/loadavg)" >>"$WORK/machine.txt"
python3 "$SCRIPTS/bench_summary.py" "$WORK" | tee "$WORK/summary.md"
