#!/usr/bin/env bash
# One-day update on a 4-week archive against the full reprocess (docs/bench.md,
# "Incremental reprocessing"): simulate 28 days of one instrument (cached), reprocess
# it whole, add a new version of one mid-archive L1 day (b_123 of sensors 1 and 2
# +0.05 nT), then time `stale` (the plan) and the update run, and count the files.
# Usage: scripts/bench_incremental.sh FGMCAL [DAYS]
set -euo pipefail
BIN=$(realpath "$1"); DAYS=${2:-28}
PY=${BENCH_PYTHON:-python3}
CACHE=${BENCH_CACHE:-$HOME/.cache/fgmcal/bench}/incr-$DAYS
WORK=${BENCH_WORK:-build/bench-incremental}
T="/usr/bin/time -f %e"
if [ ! -d "$CACHE/sim/l1" ]; then
  rm -rf "$CACHE"; mkdir -p "$CACHE"
  "$BIN" simulate --out "$CACHE/sim" --days "$DAYS" --spacecraft mms1 --instruments afg --realism hard > /dev/null
fi
rm -rf "$WORK"; mkdir -p "$WORK"
cp -r "$CACHE/sim/l1" "$WORK/l1"
full=$( { $T "$BIN" reprocess --l1 "$WORK/l1" --out "$WORK/out" > "$WORK/full.log"; } 2>&1 )
day=$(ls "$WORK"/l1/mms1/afg/srvy/l1/*/*/*.nc | sort | sed -n "$((DAYS / 2))p")
"$PY" - "$day" <<'PY'
import sys, shutil, netCDF4
src = sys.argv[1]; dst = src.replace('_v1.0.0.nc', '_v1.0.1.nc'); shutil.copy(src, dst)
with netCDF4.Dataset(dst, 'a') as d:
    v = d.variables['b_123']; v.set_auto_maskandscale(False); x = v[:]
    m = abs(x) < 1e30; m[:, 2] = False; x[m] += 0.05; v[:] = x
    d.setncattr('data_version', '1.0.1')
PY
stale=$( { $T "$BIN" stale --l1 "$WORK/l1" --out "$WORK/out" --cost > "$WORK/stale.txt"; } 2>&1 )
upd=$( { $T "$BIN" reprocess --l1 "$WORK/l1" --out "$WORK/out" > "$WORK/update.log"; } 2>&1 )
products=$(find "$WORK/out" -path "$WORK/out/superseded" -prune -o -name "*_srvy_l2*" -type f -print | wc -l)
echo "archive: $DAYS days, one instrument; changed: $(basename "$day")"
echo "full reprocess: ${full} s, $(grep -o '[0-9]* products written' "$WORK/full.log")"
echo "stale (the plan): ${stale} s; $(tail -2 "$WORK/stale.txt" | head -1)"
echo "update run: ${upd} s, $(grep -o '[0-9]* products written, [0-9]* skipped' "$WORK/update.log")"
"$PY" -c "print(f'update / full: {float(\"$upd\") / float(\"$full\"):.2f}')"
