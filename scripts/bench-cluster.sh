#!/usr/bin/env bash
# make bench-cluster: the mission's shape at a size that shows scaling, on the
# private one-node Slurm (scripts/slurm-cluster.sh; root, Debian 12). Not a test.
#
#   8 instruments x 64 days at 1/2 S/s (`fgmcal simulate --rate-slow 1 --rate-fast 2`),
#   in the default formats (NetCDF-4 + CDF) and in NetCDF-4 alone, each on 8, 4, 2
#   and 1 advertised CPUs; and 8 instruments x 8 days at the mission's 8/16 S/s on 8
#   CPUs, for the cost per instrument-day: `fgmcal slurm submit --screen tasks --wait` on a fresh
#   output tree (screening as array tasks, then every stage), the products compared
#   byte for byte with `fgmcal reprocess` of the same archive, `fgmcal plan` timed
#   once the screening results are there; then the merge of 1 000, 10 000 and
#   115 000 simulated fragment records (examples/merge_bench.rs).
#
# Usage: bench-cluster.sh BIN. Environment: BENCH_CACHE (the simulated archive),
# BENCH_WORK (default build/bench-cluster), BENCH_CPUS ("8 4 2 1"), RATE_CPUS ("2": as many
# as the machine has cores, so that the CPU-s a vector are not inflated by
# oversubscription), REF_ARCHIVES ("scale": the archives whose runs are compared
# byte for byte with a `reprocess`), BENCH_SKIP (tags not run, e.g. "scale-nc-cpus1"), BENCH_FORMATS
# ("nc,cdf nc"), BENCH_REPEAT (runs per setting, default 1), BENCH_RECORDS
# ("1000 10000 115000"), BENCH_RESUME=1 (keep the settings whose result is there: a
# bench taken up again with the same binary), MERGE_BENCH (the merge_bench binary;
# default: built beside BIN). Results: $BENCH_WORK/results/*.json and summary.txt.
set -euo pipefail

BIN=$(realpath "${1:?usage: bench-cluster.sh path/to/fgmcal}")
REPO=$(cd "$(dirname "$0")/.." && pwd)
CLUSTER="$REPO/scripts/slurm-cluster.sh"
CACHE=${BENCH_CACHE:-$HOME/.cache/fgmcal/bench}
W=$(realpath -m "${BENCH_WORK:-$REPO/build/bench-cluster}")
CPUS=${BENCH_CPUS:-"8 4 2 1"}
FORMATS=${BENCH_FORMATS:-"nc,cdf nc"}
REPEAT=${BENCH_REPEAT:-1}
RECORDS=${BENCH_RECORDS:-"1000 10000 115000"}
C=$W/cluster
BIN_SHA=$(sha256sum "$BIN" | cut -c1-16)
T0=$SECONDS
TIME=/usr/bin/time

log() { echo "[bench-cluster $((SECONDS - T0))s] $*"; }
cleanup() { bash "$CLUSTER" stop "$C" >/dev/null 2>&1 || true; }
trap cleanup EXIT

mkdir -p "$W/results"
chmod 755 "$W"
export SOURCE_DATE_EPOCH=1700000000
bash "$CLUSTER" install

# Every product, offsets product and table equal byte for byte, no temporary file,
# the catalogues dump equal; prints the number of files.
compare() { # ref-dir run-dir
  local a=$1/out b=$2/out fa fb n=0
  fa=$(cd "$a" && find . -type f ! -path './slurm/*' ! -path './report/*' ! -name catalogue.sqlite ! -name '.lock' | sort)
  fb=$(cd "$b" && find . -type f ! -path './slurm/*' ! -path './report/*' ! -name catalogue.sqlite ! -name '.lock' | sort)
  [ "$fa" = "$fb" ] || { diff <(echo "$fa") <(echo "$fb") | head >&2; echo "not the same files as reprocess" >&2; return 1; }
  while read -r f; do
    cmp -s "$a/$f" "$b/$f" || { echo "$f differs from reprocess" >&2; return 1; }
    n=$((n + 1))
  done <<< "$fa"
  [ -z "$(find "$b" -name '.*.tmp')" ] || { echo "temporary files left" >&2; return 1; }
  "$BIN" catalogue dump --out "$a" > "$2/ref.dump"
  "$BIN" catalogue dump --out "$b" > "$2/run.dump"
  cmp -s "$2/ref.dump" "$2/run.dump" || { echo "catalogue dumps differ" >&2; return 1; }
  echo "$n"
}

# One archive: simulated once (cached), a reference `reprocess` per format set, then
# a cluster run per format set and advertised CPU count.
archive() { # name days rate-slow rate-fast "cpus..."
  local name=$1 days=$2 slow=$3 fast=$4 cpus_list=$5
  local sim=$CACHE/cluster-8x$days-r$slow-$fast
  if [ ! -f "$sim/done" ]; then
    log "simulating 8 instruments x $days days at $slow/$fast S/s under $sim"
    rm -rf "$sim"
    "$BIN" simulate --out "$sim" --phase 1x --start 2016-07-01 --days "$days" --rate-slow "$slow" --rate-fast "$fast" --seed 1
    touch "$sim/done"
  fi
  log "$name archive: $(du -sh "$sim/l1" | cut -f1), $(find "$sim/l1" -name '*_l1_*' | wc -l) L1 files"
  local with_ref=0
  case " ${REF_ARCHIVES:-scale} " in *" $name "*) with_ref=1 ;; esac
  for fmt in $FORMATS; do
    [ $with_ref = 1 ] || break
    local ref=$W/ref-$name-${fmt/,/+}
    # Products record the software's revision: a reference is this binary's only.
    if [ ! -f "$ref/done" ] || [ "$(cat "$ref/done")" != "$BIN_SHA" ]; then
      rm -rf "$ref"; mkdir -p "$ref"
      log "reference: fgmcal reprocess --format $fmt --jobs 2"
      (cd "$ref" && $TIME -f "%e %U %S %M" -o time.txt nice -n 5 "$BIN" reprocess --l1 "$sim/l1" --out out --format "$fmt" --jobs 2 --json > report.json)
      echo "$BIN_SHA" > "$ref/done"
    fi
    log "reference $name $fmt: $(cat "$ref/time.txt") (wall s, user s, sys s, peak KB)"
  done
  for cpus in $cpus_list; do
    timeout 120 bash "$CLUSTER" start "$C" "$cpus"
    export SLURM_CONF=$C/slurm.conf
    for fmt in $FORMATS; do
      for rep in $(seq 1 "$REPEAT"); do
        local tag=$name-${fmt/,/+}-cpus$cpus-run$rep d
        d=$W/run-$tag
        if [ "${BENCH_RESUME:-0}" = 1 ] && [ -s "$W/results/$tag.json" ]; then
          log "$tag: kept ($W/results/$tag.json)"; continue
        fi
        case " ${BENCH_SKIP:-} " in *" $tag "*|*" ${tag%-run*} "*) log "$tag: skipped (BENCH_SKIP)"; continue ;; esac
        rm -rf "$d"; mkdir -p "$d"
        : > "$C/log/jobcomp.txt"
        log "$tag: fgmcal slurm submit --screen tasks --wait ($cpus CPUs advertised)"
        (cd "$d" && $TIME -f "%e %U %S %M" -o submit-time.txt nice -n 5 "$BIN" slurm submit --l1 "$sim/l1" --out out \
          --format "$fmt" --screen tasks --cpus-per-task 1 --wait --wait-timeout 7200 > submit.txt 2>&1) \
          || { tail -n 40 "$d/submit.txt" >&2; exit 1; }
        cp "$C/log/jobcomp.txt" "$d/jobcomp.txt"
        (cd "$d" && $TIME -f "%e %U %S %M" -o plan-time.txt "$BIN" plan --l1 "$sim/l1" --out out --format "$fmt" --screen tasks > plan.txt)
        local n=0 ref=$W/ref-$name-${fmt/,/+}
        if [ $with_ref = 1 ]; then
          n=$(compare "$ref" "$d") || { echo "$tag: not identical to reprocess" >&2; exit 1; }
          log "$tag: $n files identical to reprocess, catalogue dumps equal"
        else
          ref=-
          log "$tag: not compared with reprocess (REF_ARCHIVES)"
        fi
        python3 "$REPO/scripts/bench_cluster_summary.py" run "$d" "$cpus" "$fmt" "$n" "$name" "$ref" > "$W/results/$tag.json"
        # The products are compared and counted; the run's own directory is kept.
        rm -rf "$d/out/mms"* "$d/out/catalogue.sqlite" "$d/out/superseded"
      done
    done
    bash "$CLUSTER" stop "$C"
  done
}

# Many tasks per stage: 64 days at 1/2 S/s on 8, 4, 2 and 1 CPUs.
archive scale 64 1 2 "$CPUS"
# The mission's density (about 1.2 M vectors per instrument-day): 8 days at 8/16 S/s.
archive rate 8 8 16 "${RATE_CPUS:-2}"

# The merge at the mission's size, simulated: fragments of synthetic records made
# from a real run's (the first run kept its fragments), every table a hard link of a
# real final block; the single-process merge it replaces, for comparison, up to
# BENCH_OLD_MAX records (default 10 000: it grows with the records).
OLD_MAX=${BENCH_OLD_MAX:-10000}
# (`ls | head` under pipefail fails when head closes the pipe first: take the list whole.)
frags=$(set +o pipefail; ls -d "$W"/run-scale-nc+cdf-*/out/slurm/*/fragments | head -n 1)
table=$(set +o pipefail; ls "$W"/ref-scale-*/out/mms1/afg/cal/mms1_afg_cal_*_v1.2.0.csv | head -n 1)
cd "$REPO"
MB=${MERGE_BENCH:-}
if [ -z "$MB" ]; then
  cargo build --release --quiet --example merge_bench
  MB=$(dirname "$BIN")/examples/merge_bench
fi
for n in $RECORDS; do
  log "merge of $n simulated fragment records"
  old=(); [ "$n" -le "$OLD_MAX" ] && old=(--old)
  nice -n 5 "$MB" "$n" "$W/merge-$n" "$frags" "$table" "${old[@]}" > "$W/results/merge-$n.json"
done
python3 "$REPO/scripts/bench_cluster_summary.py" table "$W"/results/*.json | tee "$W/summary.txt"
log "done"
