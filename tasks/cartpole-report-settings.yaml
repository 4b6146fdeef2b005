# The cart-pole swing-up with the report's own learning settings (Table C.1, Algorithm 2): the
# horizon grows from T_init = 2.5 s to T_max = 6.3 s, every one of the 12 policy searches runs,
# and the policy search sees p(x0) itself. tasks/cartpole.yaml departs from these three to learn
# from less interaction on every seed (its comments say why and what it measured); this file is
# the baseline of that comparison (benchmarks/results/cartpole-sweep/: 10 seeds, 96.8 % median
# success after 63.8 s of interaction).
extends: cartpole.yaml
name: cartpole-report-settings
reproduces: "3.2"
horizon:
  initial: 2.5     # s, T_init (Table C.1)
  max: 6.3         # s, T_max (Table C.1)
optimizer:
  start_spread: 1.0
  start_spread_from: first_search
  restart_centres: initial        # the report's policy initialisation (footnote 20) ...
  restarts_until: cost_below      # ... and the restarts its benchmark ran with
stopping:
  successful_trials: null
  hold_policy: false
