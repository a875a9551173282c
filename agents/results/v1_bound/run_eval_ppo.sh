#!/bin/bash
# The fifth pass's PPO-Lag runs on risk_advisor: held-out evaluation (2,000 paired episodes per
# model, three at once, niced; --predict batch), the merge against the tuned rule, the settle figures.
set -e
R=agents/results/v1_bound
export PYTHONPATH=$PWD:$PWD/src
for S in 0 1 2; do
  ( /usr/bin/time -f "%e s wall %U s user" nice -n 10 python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 \
      --policies agents/runs/ppo_lag_risk_level1_$S --episodes 2000 --lanes 16 --threads 1 --predict batch --json --no-plots \
      --out $R/heldout/ppo_lag_risk_level1_$S > $R/heldout/ppo_lag_risk_level1_$S.log 2>&1 ) &
done
wait
python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference tuned_rule --no-plots \
    --merge $R/heldout/risk_advisors agents/results/v1_level1/baselines2000 $R/heldout/ppo_lag_risk_level1_{0,1,2} \
    --out $R/ppo_vs_tuned > $R/ppo_vs_tuned.log 2>&1
python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference risk_advisor_0 --no-plots \
    --merge $R/heldout/risk_advisors $R/heldout/ppo_lag_risk_level1_{0,1,2} --out $R/ppo_vs_advisor > $R/ppo_vs_advisor.log 2>&1
