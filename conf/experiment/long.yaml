# @package _global_
# make train's defaults with an hour of PPO instead of 760 s, for a policy that is done learning:
# on this 2-core machine make train's budget buys ~10 M env steps, and the held-out success still
# rises to ~48 M (docs/training.md, "How far training goes"). The run writes what make train writes.
time_budget_s: 3600
