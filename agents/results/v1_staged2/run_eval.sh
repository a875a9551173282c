#!/bin/bash
# The fourth pass's held-out evaluation (2,000 paired episodes per model, three at once, niced),
# the headline merge against the tuned rule and against the staged rule, and the settle figures.
set -e
R=agents/results/v1_staged2
export PYTHONPATH=$PWD:$PWD/src
for S in 0 1 2; do
  ( /usr/bin/time -f "%e s wall %U s user" nice -n 10 python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 \
      --policies agents/runs/ppo_lag_decide_level1_$S --episodes 2000 --lanes 16 --threads 1 --json --no-plots \
      --out $R/heldout_ppo_lag_decide_level1_$S > $R/heldout_ppo_lag_decide_level1_$S.log 2>&1 ) &
done
wait
S3=agents/results/v1_staged
python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference tuned_rule \
    --merge agents/results/v1_level1/baselines2000 $S3/staged2000 $S3/heldout_ppo_lag_staged_level1_2 \
    $R/heldout_ppo_lag_decide_level1_{0,1,2} --curves agents/runs/ppo_lag_decide_level1_{0,1,2} \
    --out $R/headline > $R/headline.log 2>&1
python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 --reference staged_rule \
    --merge $S3/staged2000 $S3/heldout_ppo_lag_staged_level1_2 $R/heldout_ppo_lag_decide_level1_{0,1,2} \
    --no-plots --out $R/vs_staged > $R/vs_staged.log 2>&1
python $R/settle.py agents/runs/ppo_lag_decide_level1_{0,1,2} --out $R/settle.json
