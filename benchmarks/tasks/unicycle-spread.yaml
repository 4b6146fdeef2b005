# The shipped unicycle (Table C.4's horizon, grown from 1 s to 10 s) with the policy searches on
# p(x0) widened 1.5 times from the first search, and a second policy search from a fresh
# initialisation until the first predicted success. Issue 32: the shipped task's seeds fall in
# 7.5-12.1 % of the test rollouts, nearly all within the first 2 s, from the tails of
# p(x0) = N(0, 0.25^2 I) (benchmarks/results/unicycle.md); a seed outside the benchmarks stayed at
# A_T 0.92 with its 1-s horizon never growing. The unicycle has no swing-up to find first, so the
# cart-pole's reason to wait for a predicted success before widening does not apply.
extends: ../../tasks/unicycle.yaml
name: unicycle-spread
reproduces: null   # an experiment: no row of Table 3.12
optimizer:
  policy_restarts: 1
  start_spread: 1.5
