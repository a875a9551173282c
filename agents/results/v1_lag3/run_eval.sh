#!/bin/bash
# The seventh to ninth passes' evaluations (PLAN.md, PLAN8.md, PLAN9.md), niced; the advisors by their folders' paths:
#   l1_heldout   level 1, seeds 100000-101999: lag3_l1_{0,1,2}, merged with v1_level1/baselines2000, criteria.py
#   l1_fresh500k level 1, seeds 500000-501999 (new): lag3_l1_{0,1,2}, tuned_rule, oracle, hold_always, criteria.py
#                (its replays in runs/cache_eval_500k, a copy of the committed table: that one grows only by held-out rows)
#   l2_heldout   level 2, seeds 100000-101999: lag3_l2_{0,1,2}, merged with v1_levels/level2_baselines2000, level_criteria.py
#   l8_heldout, l8_fresh600k  the eighth pass: lag8_l1_{0,1,2} on 100000-101999 and on the new set 600000-601999
#   l9_heldout, l9_fresh700k  the ninth pass: lag9_l1_{0,1,2} on 100000-101999 and on the new set 700000-701999
# Usage: bash agents/results/v1_lag3/run_eval.sh [l1_heldout|l1_fresh500k|l2_heldout|l8_heldout|...]
set -e
R=agents/results/v1_lag3
A=$R/advisors
export PYTHONPATH=$PWD:$PWD/src OMP_NUM_THREADS=1
EV="python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --lanes 16 --threads 1 --json --no-plots"
T="/usr/bin/time -f %e_s_wall_%U_s_user"

heldout_l1() {  # NAME PREFIX: the three advisors on the held-out set, merged with the committed baselines
  $T nice -n 10 $EV --level 1 --policies $A/${2}{0,1,2} --episodes 2000 --base-seed 100000 \
    --out $R/${1}_runs > $R/${1}_runs.log 2>&1
  python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference tuned_rule \
    --merge $R/${1}_runs agents/results/v1_level1/baselines2000 --out $R/$1 > $R/$1.log 2>&1
  python agents/results/v1_lag/criteria.py $R/$1 --runs $A --prefix $2 >> $R/$1.log
}

fresh_l1() {  # NAME PREFIX BASE_SEED: the three advisors and the baselines on a new set, in a copy of the table
  local cache=runs/cache_eval_$(($3 / 1000))k
  [ -d $cache ] || { mkdir -p $cache; cp agents/data/outcomes/speedadvisory_v1_level1_* $cache/; }
  $T nice -n 10 $EV --level 1 --policies $A/${2}{0,1,2} tuned_rule oracle hold_always --episodes 2000 \
    --base-seed $3 --outcome-cache $cache --reference tuned_rule --out $R/$1 > $R/$1.log 2>&1
  python agents/results/v1_lag/criteria.py $R/$1 --runs $A --prefix $2 >> $R/$1.log
}

WHAT=${*:-l1_heldout l1_fresh500k l2_heldout}
for w in $WHAT; do
  case $w in
    l1_heldout) heldout_l1 l1_heldout lag3_l1_ ;;
    l1_fresh500k) fresh_l1 l1_fresh500k lag3_l1_ 500000 ;;
    l8_heldout) heldout_l1 l8_heldout lag8_l1_ ;;
    l8_fresh600k) fresh_l1 l8_fresh600k lag8_l1_ 600000 ;;
    l9_heldout) heldout_l1 l9_heldout lag9_l1_ ;;
    l9_fresh700k) fresh_l1 l9_fresh700k lag9_l1_ 700000 ;;
    l2_heldout)
      $T nice -n 10 $EV --level 2 --policies $A/lag3_l2_{0,1,2} --episodes 2000 --base-seed 100000 \
        --out $R/l2_heldout_runs > $R/l2_heldout_runs.log 2>&1
      python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 2 --reference tuned_rule \
        --merge $R/l2_heldout_runs agents/results/v1_levels/level2_baselines2000 --out $R/l2_heldout > $R/l2_heldout.log 2>&1
      for S in 0 1 2; do
        python agents/level_criteria.py $R/l2_heldout --level 2 --policy lag3_l2_$S >> $R/l2_heldout.log
        cp $R/l2_heldout/criteria_level2.json $R/l2_heldout/criteria_level2_lag3_l2_$S.json
      done ;;
    *) echo "unknown evaluation $w" >&2; exit 2 ;;
  esac
done
