# Seeds and sweeps in parallel on this machine: ur10rl-train -m hydra/launcher=local seed=0,1,2
# (hydra-joblib-launcher, `pip install 'ur10rl[sweep]'`). Each job is a whole ur10rl-train run in its own
# process and run directory (multirun/<date>/<time>/<n>). Training takes every core it is given: on a
# small machine keep n_jobs x torch threads within the cores (n_jobs: 2 on 2 cores halves each run's speed).
defaults:
  - joblib
  - _self_

n_jobs: 2
backend: loky
