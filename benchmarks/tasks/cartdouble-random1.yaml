# Experiment (benchmarks): the shipped tasks/cartdouble.yaml until session 18 -- Table C.3 with one
# random rollout of T_init, 300 inducing inputs above 300 points and no policy restarts (results:
# 0 % success, benchmarks/results/cartdouble-random1.md).
extends: ../../tasks/cartdouble.yaml
name: cartdouble-random1
reproduces: null   # an experiment: no row of Table 3.11
policy:
  centre_variance: null  # unset: the centres from the policy input's distribution under p(x0)
random_rollouts:
  count: 1         # not given: our choice, one rollout of T_init as for the cart-pole
model:
  # Table C.3: 300 inducing points. Section 3.8.1 switches to the sparse GP above 250 points,
  # which would give more inducing points than data between 251 and 300 points: our threshold is
  # 300 instead.
  sparse: {inducing_points: 300, threshold: 300}
optimizer:
  policy_restarts: 0
  restart_patience: null
