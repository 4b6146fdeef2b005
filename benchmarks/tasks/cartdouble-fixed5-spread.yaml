# The cart-pole's recipe (tasks/cartpole.yaml's three departures) on the cart-double pendulum: a
# fixed horizon from the first search, the stopping rule with the policy held and a prediction
# that must succeed through the test's 20 s, and the start spread once a search predicts success.
# Issue 32: with Table C.3's grown horizon (40 -> 99 steps) one seed in three never predicts
# success in 25 searches (benchmarks/results/cartdouble.md) and a seed takes 8-12 h.
extends: ../../tasks/cartdouble.yaml
name: cartdouble-fixed5-spread
reproduces: null   # an experiment: no row of Table 3.11
horizon:
  # The reference implementation's cart-double uses a fixed 5 s; at 3 s a swing-up that arrives
  # at 2-2.8 s (Fig. 3.30) earns no more than the whip (benchmarks/tasks/cartdouble-t5.yaml).
  initial: 5.025   # s, 67 steps
  max: 5.025
optimizer:
  start_spread: 1.5
  start_spread_from: predicted_success
stopping:
  successful_trials: 3
  hold_policy: true
  predicted_through_test: true
