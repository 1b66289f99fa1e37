#!/usr/bin/env bash
# The reward-selection study (issue 14, section 2; docs/experiments.md, "Which reward state to keep"): the paper's
# data and labels (500k transitions, 2,000 SPLC queries), eight reward variants trained by `splc reward train`, each
# relabelled into one dataset and given to IQL with the same seed and steps, then 500 test cases; finally the table
# and the plot (services/report/reward_study.py). Resumable: a step whose output exists is skipped, so the same
# command continues a stopped study. About 3.5 h on 2 cores.
#   deploy/reward_study.sh OUT            (RL_STEPS=24000, REWARD_STEPS=3000, SEED=0 by default; IQL_SEEDS, e.g.
#                                          "1 2": more IQL seeds on the same rewards, as iql-s1-NAME, eval-s1-NAME.json;
#                                          WINDOW: the pipeline's read-out by default (episode); the session-17 table in
#                                          docs/experiments.md was made with WINDOW=sliding)
# Beside another job (a compare, `splc up`) give it a hub of its own, SPLC_HUB=tcp/127.0.0.1:PORT: the launcher refuses
# services whose names a live one on the bus holds. One training at a time on a 2-core machine.
set -uo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 1 ] || { echo "usage: deploy/reward_study.sh OUT" >&2; exit 2; }
S=$(mkdir -p "$1" && cd "$1" && pwd)
if [ -x .venv/bin/splc ]; then SPLC=.venv/bin/splc; PY=.venv/bin/python; else SPLC=splc; PY=python3; fi
RL_STEPS=${RL_STEPS:-24000}; REWARD_STEPS=${REWARD_STEPS:-3000}; SEED=${SEED:-0}; IQL_SEEDS=${IQL_SEEDS:-}
WINDOW=${WINDOW:-$("$PY" -c 'from services.jobs.sizes import SIZES; print(SIZES["paper"].reward_window)')}
log() { echo "$(date +%T) $*" | tee -a "$S/study.log"; }
step() {  # step NAME OUTPUT command...: runs the command unless OUTPUT exists; its JSON goes to NAME.json
  local name=$1 output=$2; shift 2
  [ -e "$output" ] && return 0
  "$@" --json > "$S/$name.json" 2> "$S/$name.err"; log "$name exit $?"
}
step collect "$S/collect/dataset" $SPLC collect --world reference --transitions 500000 --out "$S/collect" --no-progress
step label "$S/labels/preferences.npz" $SPLC label "$S/collect" --method splc --queries 2000 --seed "$SEED" --out "$S/labels"
step relabel-hr "$S/data" $SPLC reward relabel --dataset "$S/collect" --column hr --out "$S/data"
reward() {  # reward NAME flags...: a reward variant, relabelled into S/data as column NAME (z-scored and read out as the pipeline's)
  local name=$1; shift
  step "reward-$name" "$S/reward-$name/reward_model.pt" $SPLC reward train --labels "$S/labels" --dataset "$S/collect" \
    --batch-size 64 --threads 2 --seed "$SEED" "$@" --out "$S/reward-$name"
  step "relabel-$name" "$S/relabel-$name.json" $SPLC reward relabel --dataset "$S/data" --column "$name" --normalise zscore --window "$WINDOW" \
    --model "$S/reward-$name/reward_model.pt" --out "$S/data"
}
V="--validation-fraction 0.1 --steps $REWARD_STEPS"
reward w-auc $V --selection auc                         # world-frame actions, kept by the label-free AUC
reward w-val $V --selection validation --patience 5     # kept by validation accuracy (the paper size's rule)
reward w-last $V --selection last                       # no early stop: the last state
reward q300 --selection last --steps 300                # the quick size's recipe: 300 steps, no split
reward g-auc $V --selection auc --action-frame goal     # goal-frame actions, by AUC
reward g-val $V --selection validation --patience 5 --action-frame goal
reward g-t2 $V --selection validation --patience 20 --batch-size 256 --action-frame goal  # Table II's batch, goal frame: the 0.905 recipe
reward e3-last $V --selection last --ensemble 3          # an ensemble of three (the reference's), the last state
VARIANTS="w-val w-auc w-last q300 g-auc g-val g-t2 e3-last"
policy() {  # policy NAME COLUMN RL_SEED: IQL on the column, then its 500 test cases
  local name=$1 column=$2 seed=$3
  step "iql-$name" "$S/iql-$name/policy/policy.pt" $SPLC train --dataset "$S/data" --reward "$column" --algo iql \
    --encoder deepsets --steps "$RL_STEPS" --reward-scale 0.1 --actor-lr 0.001 --seed "$seed" --perception truth \
    --eval-perception truth --eval-every 4000 --eval-episodes 200 --keep-best --out "$S/iql-$name/policy"
  step "eval-$name" "$S/iql-$name/eval" $SPLC evaluate "$S/iql-$name/policy/policy.pt" --episodes 500 --label "iql-$name" \
    --out "$S/iql-$name/eval"
}
for c in $VARIANTS; do policy "$c" "$c" "$SEED"; done
for k in $IQL_SEEDS; do  # the same rewards, other RL seeds
  [ "$k" = "$SEED" ] && continue
  for c in $VARIANTS; do policy "s$k-$c" "$c" "$k"; done
done
"$PY" -m services.report.reward_study "$S"
