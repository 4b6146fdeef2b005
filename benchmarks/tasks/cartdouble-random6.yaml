# Experiment (benchmarks): benchmarks/tasks/cartdouble-random1.yaml (Table C.3) with six random
# initial rollouts (18 s) instead of one.
extends: cartdouble-random1.yaml
name: cartdouble-random6
random_rollouts:
  # Not given: six rollouts of T_init (18 s, 240 points), as benchmarks/tasks/pendubot-random6.yaml
  # (where six instead of one let the searches leave the spinning optimum).
  count: 6
