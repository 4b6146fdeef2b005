# Experiment (benchmarks): benchmarks/tasks/cartdouble-random1.yaml (Table C.3) with six random
# initial rollouts (18 s) instead of one
# and a sparse GP of 500 inducing inputs (full GP up to 500 points) instead of 300, the two changes
# that took the Pendubot out of its whip (benchmarks/notes/pendubot-random6-m500.md).
extends: ../../tasks/cartdouble.yaml
name: cartdouble-random6-m500
reproduces: null   # an experiment: no row of Table 3.11
policy:
  centre_variance: null  # as cartdouble-random1: the policy input's distribution under p(x0)
optimizer:
  policy_restarts: 0       # as cartdouble-random1
  restart_patience: null
