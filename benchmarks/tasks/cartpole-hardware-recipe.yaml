# The hardware cart-pole (tasks/cartpole-hardware.yaml) with the shipped cart-pole's recipe:
# a fresh restart of each policy search until one predicts success, the start spread once one
# does, and the stopping rule with the policy held. Issue 32 / 34: with the task as it is, seeds
# 3 and 4 of five do not learn (0.0 %, 46.5 %) and seed 1 trades a 99 % policy for a 76 % one
# in its last search (benchmarks/notes/cartpole-hardware.md).
extends: ../../tasks/cartpole-hardware.yaml
name: cartpole-hardware-recipe
reproduces: null   # an experiment: Table 3.6 is the task's
policy_searches: 15  # an upper bound: the rule ends a run once it has learned
model:
  # The full GP throughout (at most 2 x 25 + 15 x 25 = 425 points; the 25-step objective costs
  # ~0.2 s there). With the default FITC from 250 points and 250 inducing inputs, a first pilot
  # of this file (seed 1, search 9, n = 275) predicted its held 99 % policy to fall (V 14.3,
  # cost at T 0.93), where the full GP with the same hyperparameters predicted success (V 9.25,
  # cost at T 0.15; the simulator: V 6.9), and the stopping rule's count broke
  # (benchmarks/diagnose_model.py).
  sparse: {threshold: 1000}
optimizer:
  policy_restarts: 1
  start_spread: 1.5
  start_spread_from: predicted_success
stopping:
  successful_trials: 3
  hold_policy: true
  # The cart-pole's 0.05 allows a predicted tip spread at T of about a fifth of the cost width
  # (5 cm there, success 3 cm); the 7-cm cost width here makes that 1.5 cm against a success
  # distance of 2 cm, and the searches whose policies hold 99 % of the test rollouts predict
  # the cost at T with a standard deviation of 0.1-0.13. 0.3: a spread of about 2-3 cm.
  error_bar: 0.3
