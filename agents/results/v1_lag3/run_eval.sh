#!/bin/bash
# The seventh pass's evaluations (PLAN.md), niced; the advisors by their folders' paths:
#   l1_heldout   level 1, seeds 100000-101999: lag3_l1_{0,1,2}, merged with v1_level1/baselines2000, criteria.py
#   l1_fresh500k level 1, seeds 500000-501999 (new): lag3_l1_{0,1,2}, tuned_rule, oracle, hold_always, criteria.py
#                (its replays in runs/cache_eval_500k, a copy of the committed table: that one grows only by held-out rows)
#   l2_heldout   level 2, seeds 100000-101999: lag3_l2_{0,1,2}, merged with v1_levels/level2_baselines2000, level_criteria.py
#   l8_heldout, l8_fresh600k  the eighth pass (PLAN8.md): lag8_l1_{0,1,2} on 100000-101999 (merged with the baselines)
#                and on the new set 600000-601999 (with tuned_rule, oracle, hold_always; replays in runs/cache_eval_600k)
# Usage: bash agents/results/v1_lag3/run_eval.sh [l1_heldout|l1_fresh500k|l2_heldout ...]
set -e
R=agents/results/v1_lag3
A=$R/advisors
export PYTHONPATH=$PWD:$PWD/src OMP_NUM_THREADS=1
EV="python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --lanes 16 --threads 1 --json --no-plots"
T="/usr/bin/time -f %e_s_wall_%U_s_user"
WHAT=${*:-l1_heldout l1_fresh500k l2_heldout}
for w in $WHAT; do
  case $w in
    l1_heldout)
      $T nice -n 10 $EV --level 1 --policies $A/lag3_l1_{0,1,2} --episodes 2000 --base-seed 100000 \
        --out $R/l1_heldout_runs > $R/l1_heldout_runs.log 2>&1
      python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference tuned_rule \
        --merge $R/l1_heldout_runs agents/results/v1_level1/baselines2000 --out $R/l1_heldout > $R/l1_heldout.log 2>&1
      python agents/results/v1_lag/criteria.py $R/l1_heldout --runs $A --prefix lag3_l1_ >> $R/l1_heldout.log ;;
    l1_fresh500k)
      [ -d runs/cache_eval_500k ] || { mkdir -p runs/cache_eval_500k; cp agents/data/outcomes/speedadvisory_v1_level1_* runs/cache_eval_500k/; }
      $T nice -n 10 $EV --level 1 --policies $A/lag3_l1_{0,1,2} tuned_rule oracle hold_always --episodes 2000 \
        --base-seed 500000 --outcome-cache runs/cache_eval_500k --reference tuned_rule --out $R/l1_fresh500k > $R/l1_fresh500k.log 2>&1
      python agents/results/v1_lag/criteria.py $R/l1_fresh500k --runs $A --prefix lag3_l1_ >> $R/l1_fresh500k.log ;;
    l2_heldout)
      $T nice -n 10 $EV --level 2 --policies $A/lag3_l2_{0,1,2} --episodes 2000 --base-seed 100000 \
        --out $R/l2_heldout_runs > $R/l2_heldout_runs.log 2>&1
      python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 2 --reference tuned_rule \
        --merge $R/l2_heldout_runs agents/results/v1_levels/level2_baselines2000 --out $R/l2_heldout > $R/l2_heldout.log 2>&1
      for S in 0 1 2; do
        python agents/level_criteria.py $R/l2_heldout --level 2 --policy lag3_l2_$S >> $R/l2_heldout.log
        cp $R/l2_heldout/criteria_level2.json $R/l2_heldout/criteria_level2_lag3_l2_$S.json
      done ;;
    l8_heldout)
      $T nice -n 10 $EV --level 1 --policies $A/lag8_l1_{0,1,2} --episodes 2000 --base-seed 100000 \
        --out $R/l8_heldout_runs > $R/l8_heldout_runs.log 2>&1
      python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference tuned_rule \
        --merge $R/l8_heldout_runs agents/results/v1_level1/baselines2000 --out $R/l8_heldout > $R/l8_heldout.log 2>&1
      python agents/results/v1_lag/criteria.py $R/l8_heldout --runs $A --prefix lag8_l1_ >> $R/l8_heldout.log ;;
    l8_fresh600k)
      [ -d runs/cache_eval_600k ] || { mkdir -p runs/cache_eval_600k; cp agents/data/outcomes/speedadvisory_v1_level1_* runs/cache_eval_600k/; }
      $T nice -n 10 $EV --level 1 --policies $A/lag8_l1_{0,1,2} tuned_rule oracle hold_always --episodes 2000 \
        --base-seed 600000 --outcome-cache runs/cache_eval_600k --reference tuned_rule --out $R/l8_fresh600k > $R/l8_fresh600k.log 2>&1
      python agents/results/v1_lag/criteria.py $R/l8_fresh600k --runs $A --prefix lag8_l1_ >> $R/l8_fresh600k.log ;;
    *) echo "unknown evaluation $w" >&2; exit 2 ;;
  esac
done
