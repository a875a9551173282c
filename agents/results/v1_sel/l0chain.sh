#!/usr/bin/env bash
# Level 0 for one seed, after that seed's level-2 chain (so the machine keeps <= 3 of these
# jobs): the 3e5-step training with checkpoints, then chain.sh 0 SEED. Usage: l0chain.sh SEED WAIT_PID
set -euo pipefail
S=$1; W=${2:-}
cd "$(dirname "$0")/../../.."
export PYTHONPATH=$PWD:$PWD/src
if [ -n "$W" ]; then while kill -0 "$W" 2>/dev/null; do sleep 20; done; fi
echo "$(date -u +%T) train level 0 seed $S"
/usr/bin/time -v nice -n 10 python agents/train.py --algo ppo_lag --env railwind/SpeedAdvisory-v1 --level 0 --seed $S \
    --n-timesteps 300000 --threads 1 \
    --hp 'wrapper_kwargs={mode: residual_hold, residual_rule: tuned_rule, residual_scale: 0.05, hold_bias: 0.5}' \
    --checkpoint-every 20480 --quiet --run-dir agents/runs/ppo_lag_level0_sel_$S > agents/results/v1_sel/train_level0_sel_$S.log 2>&1
exec agents/results/v1_sel/chain.sh 0 $S
