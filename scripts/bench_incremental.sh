#!/usr/bin/env bash
# One-day update on a 4-week archive against the full reprocess (docs/bench.md,
# "Incremental reprocessing"): simulate 28 days of one instrument (cached), reprocess
# it whole, add a new version of one mid-archive L1 day (b_123 of sensors 1 and 2
# +0.05 nT), then time `stale` (the plan), the update run and a run with nothing to
# do, and count the files. BENCH_SIM_ARGS adds simulate options (the year case
# samples at 2/4 S/s to fit a disk: docs/bench.md says why that bounds the ratio).
# BENCH_RUN_ARGS adds options to every reprocess and stale run (e.g. --config F).
# Usage: scripts/bench_incremental.sh FGMCAL [DAYS]
set -euo pipefail
BIN=$(realpath "$1"); DAYS=${2:-28}
PY=${BENCH_PYTHON:-python3}
SIM_ARGS=${BENCH_SIM_ARGS:-}
read -r -a RUN_ARGS <<< "${BENCH_RUN_ARGS:-}"
CACHE=${BENCH_CACHE:-$HOME/.cache/fgmcal/bench}/incr-$DAYS$(echo "$SIM_ARGS" | tr -d ' -')
WORK=${BENCH_WORK:-build/bench-incremental}
# Wall seconds of a command (its output to $1.log, its stderr to $1.err).
timed() {
  local tag=$1; shift
  /usr/bin/time -f %e -o "$WORK/$tag.time" "$@" > "$WORK/$tag.log" 2> "$WORK/$tag.err"
  cat "$WORK/$tag.time"
}
if [ ! -d "$CACHE/sim/l1" ]; then
  rm -rf "$CACHE"; mkdir -p "$CACHE"
  # shellcheck disable=SC2086
  "$BIN" simulate --out "$CACHE/sim" --days "$DAYS" --spacecraft mms1 --instruments afg --realism hard $SIM_ARGS > /dev/null
fi
rm -rf "$WORK"; mkdir -p "$WORK"
cp -r "$CACHE/sim/l1" "$WORK/l1"
full=$(timed full "$BIN" reprocess --l1 "$WORK/l1" --out "$WORK/out" "${RUN_ARGS[@]}")
day=$(ls "$WORK"/l1/mms1/afg/srvy/l1/*/*/*.nc | sort | sed -n "$((DAYS / 2))p")
"$PY" - "$day" <<'PY'
import sys, shutil, netCDF4
src = sys.argv[1]; dst = src.replace('_v1.0.0.nc', '_v1.0.1.nc'); shutil.copy(src, dst)
with netCDF4.Dataset(dst, 'a') as d:
    v = d.variables['b_123']; v.set_auto_maskandscale(False); x = v[:]
    m = abs(x) < 1e30; m[:, 2] = False; x[m] += 0.05; v[:] = x
    d.setncattr('data_version', '1.0.1')
PY
stale=$(timed stale "$BIN" stale --l1 "$WORK/l1" --out "$WORK/out" --cost "${RUN_ARGS[@]}")
upd=$(timed update "$BIN" reprocess --l1 "$WORK/l1" --out "$WORK/out" "${RUN_ARGS[@]}")
noop=$(timed noop "$BIN" reprocess --l1 "$WORK/l1" --out "$WORK/out" "${RUN_ARGS[@]}")
echo "archive: $DAYS days, one instrument; changed: $(basename "$day")"
echo "full reprocess: ${full} s, $(grep -o '[0-9]* products written' "$WORK/full.log")"
echo "stale (the plan): ${stale} s; $(tail -2 "$WORK/stale.log" | head -1)"
echo "update run: ${upd} s, $(grep -o '[0-9]* products written, [0-9]* skipped' "$WORK/update.log")"
echo "no-op run: ${noop} s, $(grep -o 'nothing to do.*' "$WORK/noop.log")"
"$PY" -c "print(f'update / full: {float(\"$upd\") / float(\"$full\"):.4f}; no-op / full: {float(\"$noop\") / float(\"$full\"):.4f}')"
