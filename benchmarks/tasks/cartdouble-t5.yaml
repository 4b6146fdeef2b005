# Experiment (benchmarks): benchmarks/tasks/cartdouble-random1.yaml (Table C.3) with
# - an initial prediction horizon of 5.025 s (67 steps) instead of Table C.3's T_init = 3 s: at 3 s a
#   swing-up that arrives at 2-2.8 s (Fig. 3.30) earns no more than the whip the searches settle
#   in (tip past the target at 1.0-1.2 s, benchmarks/notes/cartdouble-random1.md); with 5 s a catch held
#   for 2-3 s is worth 25-40 steps of low cost. (PILCO's later MATLAB release learns the
#   cart-double with a fixed 5 s horizon.)
# - the initial RBF centres drawn with footnote 20's variance 0.1 (policy.centre_variance);
# - a sparse GP of 500 inducing inputs above 500 points, as the Pendubot (notes/pendubot-random6-m500.md).
extends: ../../tasks/cartdouble.yaml
name: cartdouble-t5
reproduces: null   # an experiment: no row of Table 3.11
horizon:
  initial: 5.025   # s, 67 steps (Table C.3: T_init = 3 s; see the top of the file)
random_rollouts:
  count: 1         # not given: our choice, one rollout of T_init as for the cart-pole
optimizer:
  policy_restarts: 0       # as cartdouble-random1
  restart_patience: null
