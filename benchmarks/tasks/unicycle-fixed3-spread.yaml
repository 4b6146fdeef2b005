# The cart-pole's recipe (tasks/cartpole.yaml's three departures) on the unicycle: a fixed
# horizon from the first search, the stopping rule with the policy held, and the start spread
# once a search predicts success, plus a second policy search from a fresh initialisation until
# the first predicted success. Issue 32: the shipped task's seeds reach 87.9-92.5 % and a seed
# outside the benchmarks stayed at A_T 0.92 with its 1-s horizon never growing (0 %).
extends: ../../tasks/unicycle.yaml
name: unicycle-fixed3-spread
reproduces: null   # an experiment: no row of Table 3.12
horizon:
  # The test rollouts' falls happen within their first ~2 s (benchmarks/results/unicycle.md);
  # 3 s covers them at 60 steps (Table C.4 grows 1 -> 10 s).
  initial: 3.0
  max: 3.0
optimizer:
  policy_restarts: 1
  start_spread: 1.5
  start_spread_from: predicted_success
stopping:
  successful_trials: 3
  hold_policy: true
  # A policy trained over 3 s must also predict standing at the end of the 30-s test.
  predicted_through_test: true
