#!/usr/bin/env bash
# Table III at the paper's sizes (issue 14, section 3; docs/experiments.md, "Table III at the paper's size"): one run
# directory that stages of `splc compare --size paper --resume` fill in, cheapest first, so that the first answer
# (HR and SPLC with IQL, one seed) comes after about 5 h on 2 cores and not after days:
#   1-iql-s0   HR, SPLC x IQL x seed 0          (the shared data, the SPLC reward model: ~2.6 h, two cells)
#   2-iql      HR, SPLC x IQL x seeds 0,1,2
#   3-td3bc    ... and TD3+BC
#   4-cql      ... and CQL at CQL_STEPS steps (default 20,000: a CQL step costs ~8 IQL steps, 100k would be ~8 h a cell)
#   5-table    HR, SPLC over seeds 0,1,2 and HPR, RPR over seed 0, each with IQL, TD3+BC and CQL: the whole table
#   deploy/table_iii.sh OUT [WORLD]      (WORLD: reference by default; paper: its stages 1-2 only, as the issue asks)
# Resumable: the same command continues after a stop (finished steps and cells are reused, a finished stage is
# skipped). Each stage's compare.json, compare.md and Fig. 4 panels are kept in OUT/stages/. The settings that decide numbers
# (size, world, CQL_STEPS) must stay the same over one directory: compare refuses a --resume that changes them.
# Beside other jobs give it a hub of its own (SPLC_HUB=tcp/127.0.0.1:PORT). To free the cores for a while, stop it
# (SIGTERM to its process group; the reward model loses at most 100 steps, a policy at most resume_every) and run it again.
set -uo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 1 ] && [ $# -le 2 ] || { echo "usage: deploy/table_iii.sh OUT [WORLD]" >&2; exit 2; }
OUT=$(mkdir -p "$1/stages" && cd "$1" && pwd) || exit 1
WORLD=${2:-reference}
CQL_STEPS=${CQL_STEPS:-20000}
if [ -z "${SPLC:-}" ]; then if [ -x .venv/bin/splc ]; then SPLC=.venv/bin/splc; else SPLC=splc; fi; fi
stage() {  # stage NAME compare-flags...: one `splc compare --resume` into OUT; its table kept as stages/NAME.*
  local name=$1; shift
  [ -f "$OUT/stages/$name.json" ] && return 0
  echo "$(date +%T) $name ..." >> "$OUT/stages/stages.log"
  if $SPLC compare --size paper --world "$WORLD" --algo-rl-steps "cql=$CQL_STEPS" --resume --out "$OUT" "$@" \
      >> "$OUT/stages/$name.log" 2>&1; then
    # the stage's own Fig. 4 panels beside its table (a later stage draws its own into OUT/figures)
    rm -rf "$OUT/stages/$name-figures" && cp -r "$OUT/figures" "$OUT/stages/$name-figures"
    sed "s#](figures/#]($name-figures/#" "$OUT/compare.md" > "$OUT/stages/$name.md" \
      && cp "$OUT/compare.json" "$OUT/stages/$name.json"
    echo "$(date +%T) $name done" >> "$OUT/stages/stages.log"
  else
    echo "$(date +%T) $name failed (see $OUT/stages/$name.log)" | tee -a "$OUT/stages/stages.log" >&2
    exit 1
  fi
}
stage 1-iql-s0 --methods hr,splc --algos iql --seeds 0
stage 2-iql --methods hr,splc --algos iql --seeds 0,1,2
[ "$WORLD" = paper ] && exit 0
stage 3-td3bc --methods hr,splc --algos iql,td3bc --seeds 0,1,2
stage 4-cql --methods hr,splc --algos iql,td3bc,cql --seeds 0,1,2
stage 5-table --methods hr,hpr,rpr,splc --method-seeds hpr=0,rpr=0 --algos iql,td3bc,cql --seeds 0,1,2
