#!/usr/bin/env bash
# One training seed's chain after its training (sixth pass, PLAN.md): validate the candidates on
# the training seeds 99000-99499, (seed 0's chain: also the reference rule), select by the fixed
# rule, then the chosen policy on the 2,000 held-out paired seeds. Usage: chain.sh LEVEL SEED TRAIN_PID
set -euo pipefail
L=$1; S=$2; TPID=${3:-}
cd "$(dirname "$0")/../../.."
export PYTHONPATH=$PWD:$PWD/src
R=agents/runs/ppo_lag_level${L}_sel_$S
O=agents/results/v1_sel
T="/usr/bin/time -f %e_s_wall_%U+%S_s_cpu"
if [ -n "$TPID" ]; then while kill -0 "$TPID" 2>/dev/null; do sleep 20; done; fi
test -f $R/train_summary.json
C="$R/checkpoints/0184320 $R/checkpoints/0225280 $R/checkpoints/0266240 $R"
echo "$(date -u +%T) validate $C"
if [ "$S" = 0 ]; then
  $T nice -n 10 python agents/select_checkpoint.py rule $R --episodes 500 --out $O/rule_level${L}_val500.json
fi
$T nice -n 10 python agents/select_checkpoint.py validate $C --episodes 500
while [ ! -f $O/rule_level${L}_val500.json ]; do sleep 10; done
echo "$(date -u +%T) select"
python agents/select_checkpoint.py select $C --rule $O/rule_level${L}_val500.json --margin-points 0.2 \
    --out $O/select_level${L}_sel_$S.json --copy-to agents/runs/sel/ppo_lag_level${L}_sel_$S
echo "$(date -u +%T) held out"
$T nice -n 10 python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level $L \
    --policies agents/runs/sel/ppo_lag_level${L}_sel_$S --episodes 2000 --lanes 16 --threads 1 --workers 1 \
    --json --no-plots --out $O/heldout_ppo_lag_level${L}_sel_$S
echo "$(date -u +%T) done"
