#!/usr/bin/env bash
# `make bench`: throughput of `fgmcal reprocess` on a simulated Phase 1X archive of
# all 8 instruments (mms1-4 x afg, dfg) at 8/16 S/s. Measures, in one run:
#   - the I/O floor: nccopy of every L1 file of the archive, and, for scale, nccopy
#     of every product the 8-day run writes;
#   - end-to-end and per-stage throughput (vectors/s) and peak RSS on 1 and 2 threads;
#   - peak RSS for 4 days against 8 days of the same archive (--from/--to).
# The simulated archive is cached outside git, keyed by the simulator's arguments
# and source; only the newest one is kept. Outputs are deleted after each run.
# Not a test: it takes tens of minutes and its numbers depend on the machine.
#
# usage: scripts/bench.sh BIN   (env: BENCH_CACHE, BENCH_WORK, BENCH_FORMATS, BENCH_SMOKE)
set -euo pipefail

BIN=$(realpath "${1:-target/release/fgmcal}")
CACHE=${BENCH_CACHE:-$HOME/.cache/fgmcal/bench}
WORK=${BENCH_WORK:-build/bench}
# Products are ~45 MB (nc) and ~70 MB (cdf) per instrument-day at 8/16 S/s: one
# format keeps a run's output near 4 GB on a shared disk.
FORMATS=${BENCH_FORMATS:-nc}
TIME=/usr/bin/time

SIM_ARGS=(--phase 1x --start 2016-07-01 --days 8 --spacecraft mms1,mms2,mms3,mms4
  --instruments afg,dfg --seed 1 --rate-slow 8 --rate-fast 16 --deflate 1)
if [ -n "${BENCH_SMOKE:-}" ]; then
  # A minute's try of this script: one instrument at 0.5/1 S/s.
  SIM_ARGS=(--phase 1x --start 2016-07-01 --days 8 --spacecraft mms1 --instruments afg
    --seed 1 --rate-slow 0.5 --rate-fast 1 --deflate 1)
fi
KEY=$({ echo "${SIM_ARGS[*]}"; cat src/sim/*.rs schemas/l1.json; } | sha256sum | cut -c1-12)
SIM=$CACHE/sim-$KEY

mkdir -p "$CACHE" "$WORK"
WORK=$(realpath "$WORK")
if [ ! -d "$SIM/l1" ]; then
  # Only the newest archive is kept (each is ~0.4 GB).
  rm -rf "$CACHE"/sim-*
  echo "simulating ${SIM_ARGS[*]} into $SIM (once; cached)"
  "$BIN" simulate --out "$SIM.part" "${SIM_ARGS[@]}" --json >"$CACHE/summary.json.part"
  # The truth is not needed here and is larger than the archive.
  rm -rf "$SIM.part/truth"
  mv "$CACHE/summary.json.part" "$SIM.part/summary.json"
  mv "$SIM.part" "$SIM"
fi
echo "archive: $SIM ($(du -sh "$SIM/l1" | cut -f1))"

{
  echo "nproc=$(nproc)"
  echo "cpu=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //')"
  echo "mem_kb=$(grep MemTotal /proc/meminfo | awk '{print $2}')"
  echo "load_before=$(cut -d' ' -f1-3 /proc/loadavg)"
  echo "formats=$FORMATS"
  echo "sim=$SIM"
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
  "$TIME" -v -o "$WORK/$name.time" "$@"
  kill "$w" 2>/dev/null || true
  wait "$w" 2>/dev/null || true
}

# I/O floor: copy every L1 file with nccopy (read, decompress, recompress, write).
copy_all() {
  local dst=$1
  find "$SIM/l1" -name '*.nc' | sort | while read -r f; do
    nccopy "$f" "$dst/$(basename "$f")"
  done
}
rm -rf "$WORK/nccopy"
mkdir -p "$WORK/nccopy"
echo "I/O floor: nccopy of the L1 archive"
export -f copy_all
export SIM
step nccopy bash -c "copy_all $WORK/nccopy"
du -sb "$WORK/nccopy" | cut -f1 >"$WORK/nccopy.bytes"
rm -rf "$WORK/nccopy"

# The same floor for the bytes the run writes: nccopy of every product of the 8-day
# run (each copy deleted at once; the products are 10x the L1 bytes).
copy_products() {
  find "$1" -name '*_l2*.nc' | sort | while read -r f; do
    nccopy "$f" "$2/copy.nc"
    rm -f "$2/copy.nc"
  done
}
export -f copy_products

run() { # name, reprocess arguments...
  local name=$1
  shift
  rm -rf "$WORK/out"
  echo "reprocess $name: $*"
  step "$name" "$BIN" reprocess --l1 "$SIM/l1" --out "$WORK/out" --format "$FORMATS" --json "$@" >"$WORK/$name.json"
  du -sb "$WORK/out" | cut -f1 >"$WORK/$name.bytes"
  if [ "$name" = jobs2 ] && [ "$FORMATS" = nc ]; then
    echo "nccopy of the products of $name"
    find "$WORK/out" -name '*_l2*.nc' -print0 | du -cb --files0-from=- | tail -1 | cut -f1 >"$WORK/nccopy_products.bytes"
    step nccopy_products bash -c "copy_products $WORK/out $WORK"
  fi
  rm -rf "$WORK/out"
}
run jobs1 --jobs 1
run jobs2 --jobs 2 --from 2016-07-01 --to 2016-07-08
run days4 --jobs 2 --from 2016-07-03 --to 2016-07-06

echo "load_after=$(cut -d' ' -f1-3 /proc/loadavg)" >>"$WORK/machine.txt"
python3 scripts/bench_summary.py "$WORK" | tee "$WORK/summary.md"
