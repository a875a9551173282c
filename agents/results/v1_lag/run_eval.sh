#!/bin/bash
# The sixth pass's evaluations of the three lag_advisor runs (niced, one process at a time: they
# share the outcome table, agents/data/outcomes/, which replays what is missing):
#   validation  training seeds 99000-99999 (1,000 paired): lag_advisor_{0,1,2}, risk_advisor, tuned_rule, oracle, hold_always
#   heldout     seeds 100000-101999 (2,000 paired): lag_advisor_{0,1,2}, merged with the baselines of
#               v1_level1/baselines2000 (tuned_rule, oracle, hold_always, cwc margins) and v1_bound's risk_advisors
#   fresh300k   seeds 300000-301999 (2,000 paired, new): lag_advisor_{0,1,2}, risk_advisor, tuned_rule, oracle, hold_always
# validation and fresh300k keep their replays in their own outcome tables (runs/cache_eval_*, copies of the
# committed one, not committed: the committed table grows only by the held-out rows), so they can run
# beside the held-out one. Then criteria.py on each. Usage: bash agents/results/v1_lag/run_eval.sh [validation|heldout|fresh300k ...]
set -e
R=agents/results/v1_lag
A=$R/advisors
export PYTHONPATH=$PWD:$PWD/src OMP_NUM_THREADS=1
LAG65="risk:$A/lag65_advisor_0 risk:$A/lag65_advisor_1 risk:$A/lag65_advisor_2"
LAG="risk:$A/lag_advisor_0 risk:$A/lag_advisor_1 risk:$A/lag_advisor_2"
EV="python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --lanes 16 --threads 1 --json --no-plots"
T="/usr/bin/time -f %e_s_wall_%U_s_user"
for c in validation fresh300k; do
  [ -d runs/cache_eval_$c ] || { mkdir -p runs/cache_eval_$c; cp agents/data/outcomes/speedadvisory_v1_level1_* runs/cache_eval_$c/; }
done
mkdir -p $R/heldout
for what in "${@:-validation heldout fresh300k}"; do
  for w in $what; do
    case $w in
      validation)
        $T nice -n 10 $EV --policies $LAG risk_advisor tuned_rule oracle hold_always --episodes 1000 --base-seed 99000 --allow-training-seeds \
          --outcome-cache runs/cache_eval_validation --reference tuned_rule --out $R/validation > $R/validation.log 2>&1
        python $R/criteria.py $R/validation >> $R/validation.log ;;
      heldout)
        $T nice -n 10 $EV --policies $LAG --episodes 2000 --base-seed 100000 --out $R/heldout/lag_advisors > $R/heldout/lag_advisors.log 2>&1
        python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference tuned_rule --no-plots \
          --merge $R/heldout/lag_advisors agents/results/v1_level1/baselines2000 agents/results/v1_bound/heldout/risk_advisors \
          --out $R/headline > $R/headline.log 2>&1
        python $R/criteria.py $R/headline >> $R/headline.log ;;
      fresh300k)
        $T nice -n 10 $EV --policies $LAG risk_advisor tuned_rule oracle hold_always --episodes 2000 --base-seed 300000 \
          --outcome-cache runs/cache_eval_fresh300k --reference tuned_rule --out $R/fresh300k > $R/fresh300k.log 2>&1
        python $R/criteria.py $R/fresh300k >> $R/fresh300k.log ;;
      heldout65)  # the second round (L = 0.65 %): held-out, merged with the first round's headline inputs
        $T nice -n 10 $EV --policies $LAG65 --episodes 2000 --base-seed 100000 --out $R/heldout/lag65_advisors > $R/heldout/lag65_advisors.log 2>&1
        python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference tuned_rule --no-plots \
          --merge $R/heldout/lag65_advisors $R/heldout/lag_advisors agents/results/v1_level1/baselines2000 \
          agents/results/v1_bound/heldout/risk_advisors --out $R/headline65 > $R/headline65.log 2>&1
        python $R/criteria.py $R/headline65 --prefix lag65_advisor_ >> $R/headline65.log ;;
      validation65)
        $T nice -n 10 $EV --policies $LAG65 --episodes 1000 --base-seed 99000 --allow-training-seeds \
          --outcome-cache runs/cache_eval_validation --out $R/validation65_runs > $R/validation65_runs.log 2>&1
        python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference tuned_rule --no-plots \
          --merge $R/validation65_runs $R/validation --out $R/validation65 > $R/validation65.log 2>&1
        python $R/criteria.py $R/validation65 --prefix lag65_advisor_ >> $R/validation65.log ;;
      fresh300k65)
        $T nice -n 10 $EV --policies $LAG65 --episodes 2000 --base-seed 300000 \
          --outcome-cache runs/cache_eval_fresh300k --out $R/fresh300k65_runs > $R/fresh300k65_runs.log 2>&1
        python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference tuned_rule --no-plots \
          --merge $R/fresh300k65_runs $R/fresh300k --out $R/fresh300k65 > $R/fresh300k65.log 2>&1
        python $R/criteria.py $R/fresh300k65 --prefix lag65_advisor_ >> $R/fresh300k65.log ;;
    esac
  done
done
