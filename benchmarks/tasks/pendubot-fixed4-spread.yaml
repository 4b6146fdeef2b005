# The cart-pole's recipe (tasks/cartpole.yaml's three departures) on the Pendubot: a fixed
# horizon from the first search, the stopping rule with the policy held and a prediction that
# must succeed through the test's 10.05 s, and the start spread once a search predicts success.
# Issue 32: with the grown horizon of Table C.2 (34 -> 134 steps) one seed in three stays in the
# whip for all 40 searches (benchmarks/results/pendubot.md) and a seed takes 5-8 h.
extends: ../../tasks/pendubot.yaml
name: pendubot-fixed4-spread
reproduces: null   # an experiment: no row of Table 3.9
horizon:
  # The reference implementation's Pendubot uses a fixed 3 s (at dt = 0.05 s); 4.05 s (54 steps)
  # gives a swing-up arriving at ~2 s two seconds of balance to earn, against the whip's brief
  # pass through the target (benchmarks/notes/pendubot-random1.md).
  initial: 4.05
  max: 4.05
optimizer:
  start_spread: 1.5
  start_spread_from: predicted_success
stopping:
  successful_trials: 3
  hold_policy: true
  predicted_through_test: true
