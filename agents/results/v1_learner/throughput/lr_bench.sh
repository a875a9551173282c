cd /work/wt/learner
for rep in 1 2; do
for vec in native dummy; do
PYTHONPATH=$PWD/src python agents/train.py --algo ppo_lag --env railwind/SpeedAdvisory-v1 --level 1 --seed 0 --n-timesteps 3072 --n-envs 8 --vec $vec --hp n_steps=128 "wrapper_kwargs={mode: residual_hold, residual_rule: cwc_m0.65}" --run-dir /tmp/lr_bench_${vec}_$rep --quiet
done; done
